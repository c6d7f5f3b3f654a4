# Copyright 2026 The twbmr_ros Authors
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.

"""
The arithmetic the closed loop is written in, for one robot or for many at once.

The physics step, the control law and the supervisor are written once, against an ``xp``
namespace in the manner of the Python array API: `SCALAR` runs them on Python floats and
bools (one robot: the nodes and `twbmr_ros.core.simulator.scenario`, fast because nothing is
allocated), `ARRAY` on numpy arrays of shape (N,) with one element per robot
(`twbmr_ros.core.simulator.batch`).  Both perform the same IEEE operations in the same order, so
robot i of a batch computes what the single-robot code computes for it.

Code written against a namespace keeps to a few rules: branches that depend on values go
through `where` (both sides are evaluated); reductions guard the parts that only
matter for some robots, so the scalar path skips them (``xp.any_of``/``xp.all_of``); logical
operators are ``&``, ``|`` and `not_` (``~`` of a Python bool is an integer).
"""

import math

import numpy as np


class ScalarMath:
    """The `xp` namespace of one robot: Python floats and bools."""

    physics_kernel = None
    """A compiled integration and fall of the physics step, or None (see
    `twbmr_ros.core.simulator.kernel.CompiledArrayMath`)."""

    sin = staticmethod(math.sin)
    cos = staticmethod(math.cos)
    atan2 = staticmethod(math.atan2)
    sqrt = staticmethod(math.sqrt)
    isfinite = staticmethod(math.isfinite)
    copysign = staticmethod(math.copysign)
    absolute = staticmethod(abs)

    @staticmethod
    def floor(value):
        """Return the largest whole number <= ``value``, as a float."""
        return float(math.floor(value))

    @staticmethod
    def where(condition, if_true, if_false):
        """Return ``if_true`` if ``condition`` else ``if_false``."""
        return if_true if condition else if_false

    @staticmethod
    def clip(value, limit):
        """Return ``value`` limited to ``[-limit, limit]``: ``max(-limit, min(limit, value))``."""
        # The two comparisons of min and max, without the cost of calling them.
        upper = value if value < limit else limit
        return upper if upper > -limit else -limit

    @staticmethod
    def not_(condition):
        """Return the logical negation."""
        return not condition

    @staticmethod
    def any_of(condition):
        """Return whether ``condition`` holds (for some robot)."""
        return bool(condition)

    all_of = any_of
    """Return whether ``condition`` holds (for every robot)."""

    @staticmethod
    def all_finite(values):
        """Return whether every one of ``values`` is finite."""
        return all(map(math.isfinite, values))

    @staticmethod
    def full(value, like):
        """Return ``value`` (one robot: the value itself)."""
        return value

    @staticmethod
    def pack(values, like):
        """Return ``values`` as a tuple of the type of ``like`` (a NamedTuple such as State)."""
        return type(like)(*values)


class ArrayMath:
    """The `xp` namespace of N robots: numpy arrays of shape (N,)."""

    physics_kernel = None
    """A compiled integration and fall of the physics step, or None (see
    `twbmr_ros.core.simulator.kernel.CompiledArrayMath`)."""

    sin = staticmethod(np.sin)
    cos = staticmethod(np.cos)
    atan2 = staticmethod(np.arctan2)
    sqrt = staticmethod(np.sqrt)
    floor = staticmethod(np.floor)
    isfinite = staticmethod(np.isfinite)
    copysign = staticmethod(np.copysign)
    absolute = staticmethod(np.abs)
    where = staticmethod(np.where)
    not_ = staticmethod(np.logical_not)

    @staticmethod
    def clip(value, limit):
        """Return ``value`` limited to ``[-limit, limit]`` elementwise."""
        return np.maximum(-limit, np.minimum(limit, value))

    @staticmethod
    def any_of(condition):
        """Return whether ``condition`` holds for some robot."""
        return bool(np.any(condition))

    @staticmethod
    def all_of(condition):
        """Return whether ``condition`` holds for every robot."""
        return bool(np.all(condition))

    @staticmethod
    def all_finite(values):
        """Return, per robot, whether every one of ``values`` (rows of shape (N,)) is finite."""
        return np.isfinite(np.asarray(values)).all(axis=0)

    @staticmethod
    def full(value, like):
        """Return an array of the shape of ``like`` filled with ``value``."""
        return np.full(np.shape(like), value)

    @staticmethod
    def pack(values, like):
        """Return rows of shape (N,) as one array of shape (len(values), N)."""
        return np.array(values)


SCALAR = ScalarMath()
"""One robot: floats."""

ARRAY = ArrayMath()
"""N robots: numpy arrays of shape (N,)."""
