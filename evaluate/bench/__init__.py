"""The benchmark: run estimators on a dataset, write BOP results, score them, summarise.

One job per module: ``options`` (the bench config, :class:`RunOptions`, scenes, parameter
files), ``dataref`` (the dataset, read once: :class:`DatasetRef`), ``jobs`` (the run),
``writing`` (CSV and sidecar), ``scoring`` (the one scoring path), ``summary`` (files and tables).
"""

from .dataref import DatasetRef, csv_name, dataset_name, dataset_sha256
from .jobs import make_job, run_benchmark
from .options import (BENCH_RULES, PROTOCOLS, RunOptions, load_bench_config, parse_params_files, parse_scenes,
                      variant_names)
from .scoring import score_results, score_variants
from .summary import compact_table, invalid_note, summary_table, write_summary
from .writing import SCENE_STATUSES

__all__ = ["BENCH_RULES", "PROTOCOLS", "SCENE_STATUSES", "DatasetRef", "RunOptions", "compact_table", "csv_name", "dataset_name",
           "dataset_sha256", "invalid_note",
           "load_bench_config", "make_job", "parse_params_files", "parse_scenes", "run_benchmark", "score_results",
           "score_variants", "summary_table", "variant_names", "write_summary"]
