"""Studies (floor 8): variants × seeds through ``ndclf.rl.train``, statistics, plots, tables.

* :mod:`ndclf.study.settings` — ``StudySettings`` (the ``study:`` section of a config; defined
  in :mod:`ndclf.study_settings`, on the config's floor);
* :mod:`ndclf.study.runner` — plan, run (local process pool or Ray), summarize;
* :mod:`ndclf.study.results` — result files and summary rows;
* :mod:`ndclf.study.stats` — IQM, bootstrap intervals, probability of improvement, profiles;
* :mod:`ndclf.study.plots`, :mod:`ndclf.study.table` — PNG figures, the Markdown table;
* :mod:`ndclf.study.selection` — the headline pair by the config's ``study.selection`` rule.

Only the settings are imported here, so that importing the package stays light.
"""

from ndclf.study.settings import (ComparisonSettings, CriterionSettings, SelectionSettings,
                                  StudySettings, VariantSettings)

__all__ = ["ComparisonSettings", "CriterionSettings", "SelectionSettings", "StudySettings",
           "VariantSettings"]
