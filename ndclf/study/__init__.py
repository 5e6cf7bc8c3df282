"""Studies (floor 5): variants × seeds through ``ndclf.rl.train``, statistics, plots, tables.

* :mod:`ndclf.study.settings` — ``StudySettings`` (the ``study:`` section of a config);
* :mod:`ndclf.study.runner` — plan, run (local process pool or Ray), summarize;
* :mod:`ndclf.study.results` — result files and summary rows;
* :mod:`ndclf.study.stats` — IQM, bootstrap intervals, probability of improvement, profiles;
* :mod:`ndclf.study.plots`, :mod:`ndclf.study.table` — PNG figures, the Markdown table.

Only the settings are imported here, so that loading a config stays light.
"""

from ndclf.study.settings import (ComparisonSettings, CriterionSettings, StudySettings,
                                  VariantSettings)

__all__ = ["ComparisonSettings", "CriterionSettings", "StudySettings", "VariantSettings"]
