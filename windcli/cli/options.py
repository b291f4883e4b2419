"""Shared click option types and option groups."""

from __future__ import annotations

import math
from typing import Any

import click


class FloatList(click.ParamType):
    """Comma-separated floats: ``0.5685`` or ``0.5,0.55,0.56``."""

    name = "float[,float...]"

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> Any:
        if isinstance(value, list | tuple):
            return list(value)
        try:
            out = [float(v) for v in str(value).split(",") if v.strip() != ""]
        except ValueError:
            self.fail(f"{value!r} is not a comma-separated list of numbers", param, ctx)
        if not out:
            self.fail("expected at least one number", param, ctx)
        if any(not math.isfinite(v) for v in out):
            self.fail(f"{value!r} contains a non-finite number", param, ctx)
        return out


class Weights3(FloatList):
    name = "p1,p2,p3"

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> Any:
        out = super().convert(value, param, ctx)
        if len(out) != 3:
            self.fail(f"expected three weights p1,p2,p3, got {len(out)}", param, ctx)
        if any(v < 0 for v in out):
            self.fail(f"weights must be non-negative, got {value!r}", param, ctx)
        if not any(v > 0 for v in out):
            self.fail("at least one weight must be positive", param, ctx)
        return out


FLOAT_LIST = FloatList()
WEIGHTS = Weights3()


def finite_float(ctx: click.Context, param: click.Parameter, value: Any) -> Any:
    if value is not None and not math.isfinite(value):
        raise click.BadParameter(f"{value!r} is not a finite number")
    return value
