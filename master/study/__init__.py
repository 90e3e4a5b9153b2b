"""Parametric studies (docs/model.md §6) as plain functions: plan (`plan`), execute on a pool,
this process or a Dask cluster (`execute`, `executors`), store and resume (`store`), the job of the
command (`job`), tabulate (`table`) and plot (`plots`).  The command line (`master.cli`) only parses
options into these calls; see docs/studies.md.

The names below are loaded on first use (PEP 562): the command line's parser reads the study
names (`plan`) without importing the engines, the pool or matplotlib."""
import importlib

_EXPORTS = {
    "execute": ("CrossingInterrupted", "EngineSpec", "StudyResult", "compute_crossing", "crossing_key", "engine_spec",
                "run_points", "run_study"),
    "executors": ("DaskExecutor", "PoolExecutor", "SerialExecutor", "check_scheduler"),
    "job": ("StudyJob", "study_job"),
    "store": ("Store", "check_store"),
    "plan": ("PARAMETERS", "STUDIES", "StudySpec", "study_specs"),
    "plots": ("plot_studies",),
    "table": ("format_study_table", "write_study_csv"),
}
_WHERE = {name: module for module, names in _EXPORTS.items() for name in names}
__all__ = sorted(_WHERE)


def __getattr__(name):
    if name not in _WHERE:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{_WHERE[name]}", __name__), name)
    globals()[name] = value
    return value
