"""Studies (floor 7): variants × seeds through ``ndclf.rl.train``, statistics, plots, tables.

* :mod:`ndclf.study.settings` — ``StudySettings`` (the ``study:`` section of a config);
* :mod:`ndclf.study.runner` — plan, run (local process pool or Ray), summarize;
* :mod:`ndclf.study.results` — result files and summary rows;
* :mod:`ndclf.study.stats` — IQM, bootstrap intervals, probability of improvement, profiles;
* :mod:`ndclf.study.plots`, :mod:`ndclf.study.table` — PNG figures, the Markdown table;
* :mod:`ndclf.study.selection` — the headline pair by the config's ``study.selection`` rule.

Only the settings are imported here, so that loading a config stays light: ``ndclf.config``
(floor 6) parses the ``study:`` section with them, so :mod:`ndclf.study.settings` sits on floor 6
and this package's own imports must stay there too (``tests/test_layers.py``).
"""

from ndclf.study.settings import (ComparisonSettings, CriterionSettings, SelectionSettings,
                                  StudySettings, VariantSettings)

__all__ = ["ComparisonSettings", "CriterionSettings", "SelectionSettings", "StudySettings",
           "VariantSettings"]
