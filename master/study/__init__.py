"""Parametric studies (docs/model.md §6) as plain functions: plan (`plan`), execute on a pool,
this process or a Dask cluster (`execute`), store and resume (`store`), tabulate (`table`) and
plot (`plots`).  The command line (`master.cli`) only parses options into these calls; see
docs/studies.md."""
from .execute import (CrossingInterrupted, EngineSpec, StudyResult, compute_crossing, crossing_key, engine_spec,
                      run_points, run_study)
from .executors import DaskExecutor, PoolExecutor, SerialExecutor, check_scheduler
from .job import StudyJob, study_job
from .store import Store, check_store
from .plan import PARAMETERS, STUDIES, StudySpec, study_specs
from .plots import plot_studies
from .table import format_study_table, write_study_csv

__all__ = ["CrossingInterrupted", "check_scheduler", "DaskExecutor", "EngineSpec", "PoolExecutor", "SerialExecutor", "StudyResult", "compute_crossing",
           "crossing_key", "engine_spec", "run_points", "run_study", "Store", "PARAMETERS", "STUDIES", "StudySpec", "study_specs",
           "plot_studies", "format_study_table", "write_study_csv", "StudyJob", "study_job", "check_store"]
