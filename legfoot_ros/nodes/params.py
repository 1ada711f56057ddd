"""A node's parameters from its table (``legfoot_ros.wire.node_params``): the rclpy descriptors built
from it (``FloatingPointRange``/``IntegerRange``: rclpy itself enforces the ranges; ``read_only``;
the rule as ``additional_constraints``), every value checked by the table's rule at start and at
every set, and constructor keyword arguments that become parameter overrides.

A node class mixes in :class:`TableParameters` before ``rclpy.node.Node``, names its table in
``PARAMS`` and calls :meth:`TableParameters.declare_table` in its ``__init__``, with the named
checks of the rules that are not a range (a file that must exist, ...).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, ClassVar

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType, SetParametersResult
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.parameter import Parameter

from legfoot_ros.wire.node_params import FLOAT_MAX, INT_MAX, INT_MIN, Param, ParamTable

__all__ = ["ParameterError", "TableParameters", "descriptor", "node_kwargs"]

_TYPES = {bool: ParameterType.PARAMETER_BOOL, int: ParameterType.PARAMETER_INTEGER,
          float: ParameterType.PARAMETER_DOUBLE, str: ParameterType.PARAMETER_STRING,
          tuple: ParameterType.PARAMETER_STRING_ARRAY}

Check = Callable[[Any], str]
"""A named check: the value -> '' when it is good, else why not ("expected ..., got ...")."""


class ParameterError(InvalidParameterValueException, ValueError):
    """A parameter value refused at start (``str``: "name: expected ..., got ..."); a
    ``ValueError`` too, so that ``run_node`` ends the node with status 2 and this line."""

    def __init__(self, name: str, value: Any, reason: str) -> None:
        super().__init__(name, value, reason)
        self.reason = reason

    def __str__(self) -> str:
        return self.reason


def descriptor(p: Param) -> ParameterDescriptor:
    """The rclpy descriptor of ``p``: its type (dynamic for ``numeric``: int or float), read-only,
    description (with the unit), the rule as ``additional_constraints`` and the range as rclpy's
    range (inclusive; an open bound the next float inside it; the ``unset`` value included, the
    table's rule refusing what lies between it and the range)."""
    d = ParameterDescriptor(name=p.name, description=p.description + (f" [{p.unit}]" if p.unit else ""),
                            read_only=p.read_only, additional_constraints=p.range_text())
    if p.numeric:
        d.dynamic_typing = True
    else:
        d.type = _TYPES[p.kind]
    if not p.has_range:
        return d
    if p.kind is float:
        lo = -FLOAT_MAX if p.min is None else (math.nextafter(p.min, math.inf) if p.min_open else float(p.min))
        hi = FLOAT_MAX if p.max is None else (math.nextafter(p.max, -math.inf) if p.max_open else float(p.max))
        if p.unset is not None:
            lo, hi = min(lo, p.unset), max(hi, p.unset)
        d.floating_point_range = [FloatingPointRange(from_value=lo, to_value=hi, step=0.0)]
    elif p.kind is int:
        ilo = INT_MIN if p.min is None else int(math.floor(p.min)) + (1 if p.min_open else 0)
        ihi = INT_MAX if p.max is None else int(math.ceil(p.max)) - (1 if p.max_open else 0)
        if p.unset is not None:
            ilo, ihi = min(ilo, int(p.unset)), max(ihi, int(p.unset))
        d.integer_range = [IntegerRange(from_value=ilo, to_value=ihi, step=0)]
    return d


def _ros_value(p: Param, value: object) -> object:
    """A constructor argument as a parameter value: paths as str, tuples as lists, an int for a
    float parameter as a float."""
    if isinstance(value, Path):
        return str(value)
    if isinstance(value, tuple):
        return list(value)
    if p.kind is float and isinstance(value, int) and not isinstance(value, bool) and not p.numeric:
        return float(value)
    return value


def node_kwargs(table: ParamTable, kwargs: dict[str, Any]) -> dict[str, Any]:
    """``kwargs`` of a node's constructor as ``rclpy.node.Node`` takes them: the ones named in
    ``table`` become ``parameter_overrides`` (after any given), the others (``context``,
    ``namespace``, ``cli_args``, ...) are passed on."""
    rest = dict(kwargs)
    values = {name: rest.pop(name) for name in list(rest) if name in table}
    overrides = list(rest.pop("parameter_overrides", None) or [])
    overrides += [Parameter(name, value=_ros_value(table[name], v)) for name, v in values.items()]
    if overrides:
        rest["parameter_overrides"] = overrides
    return rest


class TableParameters:
    """Mixin for an ``rclpy.node.Node``: its parameters declared from ``PARAMS`` (see the module
    docstring)."""

    PARAMS: ClassVar[ParamTable]
    _named_checks: dict[str, Check]

    def declare_table(self, checks: Mapping[str, Check] | None = None) -> None:
        """Declare every parameter of ``PARAMS`` (its default, or the override given on the
        command line or to the constructor) with its descriptor; each value is checked by the
        table's rule and ``checks[name]`` now and at every later set. A refused value at start
        raises :class:`ParameterError`."""
        self._named_checks = dict(checks or {})
        unknown = sorted(set(self._named_checks) - {p.name for p in self.PARAMS})
        if unknown:
            raise KeyError(f"named checks of parameters not in the {self.PARAMS.node} table: {unknown}")
        node: Any = self
        node.add_on_set_parameters_callback(self._check_parameters)
        for p in self.PARAMS:
            try:
                node.declare_parameter(p.name, _ros_value(p, p.default), descriptor(p))
            except (InvalidParameterValueException, InvalidParameterTypeException) as exc:
                override = getattr(node, "_parameter_overrides", {}).get(p.name)
                value = override.value if override is not None else p.default
                raise ParameterError(p.name, value, self._reason(p.name, value) or f"{p.name}: {exc}") from None

    def _reason(self, name: str, value: object) -> str:
        """'' when ``value`` is good for parameter ``name`` (the table's rule, then its named
        check), else "name: why not"."""
        if name not in self.PARAMS or value is None:
            return ""
        reason = self.PARAMS[name].check(value)
        if not reason and name in self._named_checks:
            reason = self._named_checks[name](value)
        return f"{name}: {reason}" if reason else ""

    def _check_parameters(self, params: list[Parameter]) -> SetParametersResult:
        """on-set callback: refuse a value the rules refuse, with the reason."""
        for prm in params:
            reason = self._reason(prm.name, prm.value)
            if reason:
                return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    def _refused(self, prm: Parameter) -> SetParametersResult | None:
        """A set of a parameter that may be set refused by the rules before rclpy's range check,
        so that the reason is the rule's, as at start (read-only ones: rclpy's refusal)."""
        if prm.name not in self.PARAMS or self.PARAMS[prm.name].read_only:
            return None
        reason = self._reason(prm.name, prm.value)
        return SetParametersResult(successful=False, reason=reason) if reason else None

    def set_parameters(self, parameter_list: list[Parameter]) -> list[SetParametersResult]:
        out: list[SetParametersResult] = []
        for prm in parameter_list:
            refused = self._refused(prm)
            out += [refused] if refused is not None else super().set_parameters([prm])  # type: ignore[misc]
        return out

    def set_parameters_atomically(self, parameter_list: list[Parameter]) -> SetParametersResult:
        for prm in parameter_list:
            refused = self._refused(prm)
            if refused is not None:
                return refused
        return super().set_parameters_atomically(parameter_list)  # type: ignore[misc]
