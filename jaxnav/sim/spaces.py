"""Action and observation spaces with gymnax's interface (``n``, ``shape``, ``dtype``, ``sample(key)``,
``contains(x)``), duck-typed so that jaxnav needs no gymnax; gymnax's wrappers and PureJaxRL-style code read them
as their own.

gymnax's ``FlattenObservationWrapper`` asserts ``isinstance(space, gymnax...Box)`` and its ``StickyActionWrapper``
``isinstance(space, gymnax...Discrete)``. So when gymnax has been imported (``sys.modules``: jaxnav never imports
it, the import costs seconds), a space made here is also an instance of gymnax's class of the same name (a subclass
of both, jaxnav's methods first); otherwise it is jaxnav's class alone.
"""

from __future__ import annotations

import sys
from collections.abc import Mapping

import jax
import jax.numpy as jnp
import numpy as np

_TWINS: dict[type, type] = {}  # jaxnav class -> its subclass that is gymnax's class too


def _gymnax_twin(cls: type) -> type:
    """``cls``, or (gymnax imported) the subclass of ``cls`` and of gymnax's space of the same name."""
    base = getattr(sys.modules.get("gymnax.environments.spaces"), cls.__name__, None)
    if base is None or issubclass(cls, base):
        return cls
    if cls not in _TWINS:
        _TWINS[cls] = type(cls.__name__, (cls, base), {"__module__": cls.__module__, "__qualname__": cls.__qualname__,
                                                      "_jaxnav_class": cls})
    return _TWINS[cls]


def _restore(cls: type, fields: dict):
    """A space of jaxnav class ``cls`` with attributes ``fields`` (unpickling; the twin is chosen again)."""
    space = cls.__new__(cls)
    space.__dict__.update(fields)
    return space


class _Space:
    """Base of the spaces: an instance is also gymnax's space of its name when gymnax is imported (see above)."""

    _jaxnav_class: type | None = None

    def __new__(cls, *args, **kwargs):
        return object.__new__(_gymnax_twin(cls))

    def __reduce__(self):
        return _restore, (self._jaxnav_class or type(self), dict(self.__dict__))


class Discrete(_Space):
    """The integers ``0 .. n - 1`` (i32[])."""

    def __init__(self, num_categories: int, dtype=jnp.int32):
        if int(num_categories) < 1:
            raise ValueError(f"Discrete needs at least one category, got {num_categories}")
        self.n = int(num_categories)
        self.shape: tuple[int, ...] = ()
        self.dtype = jnp.dtype(dtype)

    def __repr__(self) -> str:
        return f"Discrete({self.n})"

    def sample(self, key) -> jax.Array:
        """i32[]: a uniform draw."""
        return jax.random.randint(key, self.shape, 0, self.n).astype(self.dtype)

    def contains(self, x) -> jax.Array:
        """bool[]: whether ``x`` is one of the integers."""
        x = jnp.asarray(x)
        return jnp.issubdtype(x.dtype, jnp.integer) & (x.shape == self.shape) & (x >= 0) & (x < self.n)


class Box(_Space):
    """Arrays of ``shape`` between ``low`` and ``high`` (scalars or arrays of ``shape``)."""

    def __init__(self, low, high, shape: tuple[int, ...], dtype=jnp.float32):
        self.low, self.high = np.asarray(low), np.asarray(high)
        self.shape = tuple(int(n) for n in shape)
        self.dtype = jnp.dtype(dtype)

    def __repr__(self) -> str:
        return f"Box(shape={self.shape}, dtype={self.dtype.name})"

    def sample(self, key) -> jax.Array:
        """A uniform draw between the bounds (finite bounds; booleans: fair coins)."""
        if self.dtype == jnp.bool_:
            return jax.random.bernoulli(key, 0.5, self.shape)
        low = jnp.broadcast_to(jnp.asarray(self.low, jnp.float32), self.shape)
        high = jnp.broadcast_to(jnp.asarray(self.high, jnp.float32), self.shape)
        return jax.random.uniform(key, self.shape, jnp.float32, low, high).astype(self.dtype)

    def contains(self, x) -> jax.Array:
        """bool[]: whether ``x`` has the shape and lies within the bounds."""
        x = jnp.asarray(x)
        if x.shape != self.shape:
            return jnp.asarray(False)
        return jnp.all((x >= jnp.asarray(self.low)) & (x <= jnp.asarray(self.high)))


class Dict(_Space):
    """A dict of spaces (the observation with its action mask)."""

    def __init__(self, spaces: Mapping):
        self.spaces = dict(spaces)

    def __repr__(self) -> str:
        return "Dict(" + ", ".join(f"{k}: {v!r}" for k, v in self.spaces.items()) + ")"

    def sample(self, key) -> dict:
        keys = jax.random.split(key, len(self.spaces))
        return {name: space.sample(k) for (name, space), k in zip(self.spaces.items(), keys)}

    def contains(self, x) -> jax.Array:
        items = x._asdict() if hasattr(x, "_asdict") else dict(x)
        return jnp.all(jnp.stack([jnp.asarray(space.contains(items[name])) for name, space in self.spaces.items()]))
