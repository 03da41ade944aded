# SPDX-License-Identifier: Apache-2.0
"""One parameter policy for every node of the suite.

- Every parameter is declared with a descriptor: description, unit, range, read-only
  where it cannot change live.
- An invalid value at start-up raises ParameterError with one line naming the node, the
  parameter, the value and the rule; rov_common.entry turns that into a non-zero exit.
  Never a silent fallback to the defaults.
- A live change is validated in the on-set callback (nothing is applied there) and
  applied in the post-set callback, after rclpy has accepted it.
"""
from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
import math
from typing import Any

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.exceptions import (
    InvalidParameterTypeException,
    InvalidParameterValueException,
)
from rclpy.node import Node
from rclpy.parameter import Parameter

from rov_common.rclpy_compat import parameter_overrides

Value = bool | int | float | str | list
# A rule returns what is wrong with a value (a short phrase), or None where it is fine.
Rule = Callable[[Any], str | None]
# A cross-parameter rule sees every value of the set (with the proposed change applied).
CrossRule = Callable[[Mapping[str, Any]], str | None]


class ParameterError(ValueError):
    """A parameter value breaks its rule; the message is one line for the operator."""


@dataclass(frozen=True)
class Param:
    """One declared parameter: its default, meaning, unit and rules."""

    name: str
    default: Value
    description: str
    unit: str = ''
    low: float | None = None
    high: float | None = None
    read_only: bool = False
    choices: tuple[str, ...] = ()
    rule: Rule | None = None
    # A phrase for the rule above, shown in the descriptor (e.g. 'a 5x5 matrix').
    rule_text: str = ''

    @property
    def kind(self) -> type:
        return type(self.default)

    def descriptor(self) -> ParameterDescriptor:
        text = self.description + (f' [{self.unit}]' if self.unit else '')
        constraints = [self.range_text()] if self.low is not None or self.high is not None else []
        if self.choices:
            constraints.append('one of ' + ', '.join(self.choices))
        if self.rule_text:
            constraints.append(self.rule_text)
        desc = ParameterDescriptor(description=text, read_only=self.read_only,
                                   additional_constraints='; '.join(constraints))
        # rclpy enforces a descriptor range itself, on start values and on live sets.
        if self.kind is float and self.low is not None and self.high is not None:
            desc.floating_point_range = [FloatingPointRange(
                from_value=float(self.low), to_value=float(self.high), step=0.0)]
        elif self.kind is int and self.low is not None and self.high is not None:
            desc.integer_range = [IntegerRange(from_value=int(self.low),
                                               to_value=int(self.high), step=1)]
        return desc

    def range_text(self) -> str:
        unit = f' {self.unit}' if self.unit else ''
        if self.low is not None and self.high is not None:
            return f'must be in [{self.low:g}, {self.high:g}]{unit}'
        if self.low is not None:
            return f'must be >= {self.low:g}{unit}'
        return f'must be <= {self.high:g}{unit}'

    def problem(self, value: Any) -> str | None:
        """Return the rule that value breaks, or None."""
        kind = self.kind
        if kind is float and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if kind is list:
            if not isinstance(value, (list, tuple)):
                return f'must be a list, not {type(value).__name__}'
        elif not isinstance(value, kind) or (kind is int and isinstance(value, bool)):
            return f'must be of type {kind.__name__}, not {type(value).__name__}'
        if kind is float and not math.isfinite(value):
            return 'must be a finite number'
        if kind in (int, float):
            if (self.low is not None and value < self.low) or (
                    self.high is not None and value > self.high):
                return self.range_text()
        if self.choices and value not in self.choices:
            return 'must be one of ' + ', '.join(repr(c) for c in self.choices)
        if self.rule is not None:
            return self.rule(value)
        return None


def _shown(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + '...'


class NodeParameters:
    """Declare a node's parameters under the one policy, validate live changes, apply after.

    values: the current value of each parameter of the set, by name.
    on_change(changed): called after rclpy accepted a live change, with the new values of
    the parameters that changed. Parameters not in the set (use_sim_time, those of other
    helpers) are left to rclpy.
    """

    def __init__(self, node: Node, params: Sequence[Param], *,
                 check: CrossRule | None = None,
                 on_change: Callable[[dict[str, Any]], None] | None = None) -> None:
        self._node = node
        self._params = {p.name: p for p in params}
        self._check = check
        self._on_change = on_change
        self.values: dict[str, Any] = {}
        overrides = parameter_overrides(node)
        for param in params:
            given = overrides.get(param.name)
            if (param.kind is float and given is not None
                    and given.type_ == Parameter.Type.INTEGER):
                # `-p rate:=5` means 5.0 to a person; rclpy would refuse it as a type error.
                overrides[param.name] = Parameter(param.name, Parameter.Type.DOUBLE,
                                                  float(given.value))
                given = overrides[param.name]
            elif (param.kind is list and param.default and isinstance(param.default[0], float)
                  and given is not None and given.type_ == Parameter.Type.INTEGER_ARRAY):
                overrides[param.name] = Parameter(param.name, Parameter.Type.DOUBLE_ARRAY,
                                                  [float(v) for v in given.value])
                given = overrides[param.name]
            try:
                value = node.declare_parameter(param.name, param.default,
                                               param.descriptor()).value
            except (InvalidParameterTypeException, InvalidParameterValueException):
                shown = given.value if given is not None else param.default
                rule = param.problem(shown) or f'must be of type {param.kind.__name__}'
                raise self.error(param.name, shown, rule) from None
            if isinstance(value, (list, tuple)) or type(value).__name__ == 'array':
                value = list(value)
            problem = param.problem(value)
            if problem:
                raise self.error(param.name, value, problem)
            self.values[param.name] = float(value) if param.kind is float else value
        if check is not None:
            problem = check(self.values)
            if problem:
                raise ParameterError(f'{node.get_name()}: invalid parameters: {problem}')
        node.add_on_set_parameters_callback(self._validate)
        node.add_post_set_parameters_callback(self._apply)

    def __getitem__(self, name: str) -> Any:
        return self.values[name]

    def error(self, name: str, value: Any, rule: str) -> ParameterError:
        return ParameterError(f'{self._node.get_name()}: invalid parameter {name}='
                              f'{_shown(value)}: {rule}')

    def _proposed(self, changes: Sequence[Parameter]) -> dict[str, Any]:
        return {p.name: (list(p.value) if isinstance(p.value, (list, tuple))
                         or type(p.value).__name__ == 'array' else p.value)
                for p in changes if p.name in self._params}

    def _validate(self, changes: list[Parameter]) -> SetParametersResult:
        proposed = self._proposed(changes)
        for name, value in proposed.items():
            param = self._params[name]
            if param.read_only:
                return SetParametersResult(successful=False,
                                           reason=f'{name} cannot change while running')
            problem = param.problem(value)
            if problem:
                return SetParametersResult(successful=False, reason=f'{name}: {problem}')
        if proposed and self._check is not None:
            problem = self._check({**self.values, **proposed})
            if problem:
                return SetParametersResult(successful=False, reason=problem)
        return SetParametersResult(successful=True)

    def _apply(self, changes: list[Parameter]) -> None:
        proposed = self._proposed(changes)
        if not proposed:
            return
        for name, value in proposed.items():
            self.values[name] = float(value) if self._params[name].kind is float else value
        if self._on_change is not None:
            self._on_change(proposed)


def params_file_problem(argv: Sequence[str]) -> str | None:
    """Return what is wrong with a --params-file argument, or None.

    Checked before rclpy.init, which would log a multi-line parser error from C first.
    """
    import yaml
    ros_args = False
    for i, arg in enumerate(argv):
        if arg == '--ros-args':
            ros_args = True
        elif arg == '--' and ros_args:
            ros_args = False
        elif ros_args and arg == '--params-file':
            if i + 1 >= len(argv):
                return '--params-file needs a file name'
            path = argv[i + 1]
            try:
                with open(path, encoding='utf-8') as stream:
                    content = yaml.safe_load(stream)
            except OSError as err:
                return f'cannot read parameter file {path}: {err.strerror}'
            except yaml.YAMLError as err:
                return f'parameter file {path} is not valid YAML: {str(err).splitlines()[0]}'
            if content is not None and not isinstance(content, dict):
                return f'parameter file {path} must hold a mapping of node names'
    return None


def positive(value: Any) -> str | None:
    """Rule: a number above zero."""
    return None if value > 0 else 'must be > 0'


def matrix_rule(rows: int, cols: int) -> Rule:
    """Rule: a flat list of rows x cols finite numbers (row-major)."""
    def rule(value: Any) -> str | None:
        if len(value) != rows * cols:
            return f'must hold {rows}x{cols} = {rows * cols} numbers, not {len(value)}'
        if not all(isinstance(v, (int, float)) and math.isfinite(v) for v in value):
            return 'must hold finite numbers only'
        return None
    return rule
