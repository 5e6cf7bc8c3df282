"""The settings of the ``study:`` section, defined in :mod:`ndclf.study_settings` (beside the
config loader, which parses the section); re-exported here, their old import path."""

from ndclf.study_settings import (BACKENDS, METRIC_RANGES, METRICS, NAME_PATTERN,  # noqa: F401
                                  REPORTABLE, RESERVED_KEYS, Backend, ComparisonSettings,
                                  CriterionSettings, Metric, SelectionSettings, StudySettings,
                                  VariantSettings)

__all__ = ["BACKENDS", "METRICS", "METRIC_RANGES", "NAME_PATTERN", "REPORTABLE",
           "RESERVED_KEYS", "Backend", "ComparisonSettings", "CriterionSettings", "Metric",
           "SelectionSettings", "StudySettings", "VariantSettings"]
