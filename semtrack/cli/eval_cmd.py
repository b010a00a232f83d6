"""``semtrack eval single|track``: the evaluation tables (single-frame and sequential)."""

from __future__ import annotations

import argparse
import functools
import importlib
from types import ModuleType

#: eval subcommand -> module providing ``add_arguments(parser)`` and ``run(args)``.
EVALUATIONS = {
    "single": ("semtrack.eval.single", "single-frame localisation recall table (paper Table 1 + ablation)"),
    "track": ("semtrack.eval.track", "sequential tracking over simulated walks (success, RMSE, convergence)"),
}


def register(sub: argparse._SubParsersAction) -> None:
    from . import HelpFormatter, add_config_options, add_force_option, add_sensor_option

    p = sub.add_parser(
        "eval",
        help="evaluate single-frame localisation or tracking",
        description="Evaluation tables over generated homes or given plans.",
        formatter_class=HelpFormatter,
    )
    evals = p.add_subparsers(dest="evaluation", metavar="EVALUATION", required=True)
    for name, (module_name, help_text) in EVALUATIONS.items():
        try:
            module = importlib.import_module(module_name)
        except ModuleNotFoundError as exc:
            if exc.name == module_name:
                continue
            raise
        q = evals.add_parser(name, help=help_text, description=help_text, formatter_class=HelpFormatter)
        module.add_arguments(q)
        add_sensor_option(q)
        add_force_option(q)
        add_config_options(q)
        q.set_defaults(func=functools.partial(_run, module), uses_cache=True)


def _run(module: ModuleType, args: argparse.Namespace) -> int:
    """Resolve the configuration for the evaluation (the eval modules never import the CLI):
    ``args.conf`` (``SemtrackConf``), ``args.settings`` (what was given), ``args.sensor_name``,
    ``args.sensor_preset`` (what ``SimulatedSensor`` takes) and ``args.provenance``."""
    from . import check_output, command_config, command_inputs, command_provenance, command_settings, sensor_choice

    inputs = command_inputs(args, *(getattr(args, "plans", None) or []))
    outs: list[str] = []
    for flag in ("json", "plot"):
        path = getattr(args, flag, None)
        if path:
            outs.append(str(check_output(path, args.force, inputs=inputs, outputs=outs)))
    args.settings = command_settings(args)
    args.sensor_name, args.sensor_preset, args.conf = sensor_choice(args, command_config(args), args.settings)
    args.provenance = command_provenance(args, args.conf)
    return module.run(args)
