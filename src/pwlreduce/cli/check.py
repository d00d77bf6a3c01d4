"""``pwlreduce check``: continuity, attractivity and the convergence LMI (pwlreduce.reduction.checks)."""

from __future__ import annotations

from ._common import _PARSER_KW, _common_model_args, _load_system, _model_epilog


# -- check (pwlreduce.reduction.checks) -----------------------------------------------------------------
def _add_check(subparsers) -> None:
    from ..reduction.checks import add_check_command

    p = add_check_command(
        subparsers, common_model_args=_common_model_args, parser_kw=_PARSER_KW, epilog=_model_epilog()
    )
    p.set_defaults(func=_cmd_check)


def _cmd_check(args) -> int:
    """Continuity, attractivity and the convergence LMI; ``--json``: one object (see pwlreduce.reduction.checks)."""
    from ..reduction.checks import run_check

    system = _load_system(args)
    return run_check(args, system)


add = _add_check
