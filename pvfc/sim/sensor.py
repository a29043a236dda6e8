"""Joint position sensor: encoder quantization, additive noise, optional one-sample delay.

The controller sees only what this returns. Quantization rounds to the nearest count:
resolution 2 pi / counts [rad] per revolution (``counts`` per joint, or ``None`` for an ideal
continuous reading). Noise is zero-mean Gaussian with standard deviation ``noise_std`` [rad],
added before quantization (the noise an encoder's electronics sees), from a seeded generator so
that runs repeat exactly.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from pvfc.exceptions import ConfigError


class Encoder:
    """Quantizing, noisy joint position sensor.

    Args:
        n: number of joints.
        counts: counts per revolution, one int for all joints, a per-joint sequence, or ``None``
            (ideal). Prismatic joints use the same count per metre of travel.
        noise_std: standard deviation of additive Gaussian noise [rad], scalar or (n,).
        delay: samples of transport delay (0 or 1).
        seed: seed of the noise generator.
    """

    def __init__(
        self,
        n: int,
        counts: int | Sequence[int] | None = None,
        noise_std: float | Sequence[float] = 0.0,
        delay: int = 0,
        seed: int = 0,
    ) -> None:
        self.n = n
        for key, value in (("encoder_counts", counts), ("noise_std", noise_std)):
            size = None if value is None else np.size(value)
            if size is not None and (np.ndim(value) > 1 or size not in (1, n)):
                raise ConfigError(
                    f"sensor.{key}: one value for every joint or one per joint ({n}); got "
                    f"{size} values")
        if counts is None:
            self.resolution = None
        else:
            c = np.broadcast_to(np.asarray(counts, dtype=float), (n,))
            if np.any(c < 1) or np.any(c != np.round(c)):
                raise ConfigError(
                    f"sensor.encoder_counts must be positive integers (counts per revolution) "
                    f"or null for an ideal sensor; got {np.asarray(counts).tolist()}"
                )
            self.resolution = 2.0 * math.pi / c
        std = np.broadcast_to(np.asarray(noise_std, dtype=float), (n,)).copy()
        if not np.all(np.isfinite(std)) or np.any(std < 0):
            raise ConfigError(f"sensor.noise_std must be >= 0 [rad]; got {std.tolist()}")
        self.noise_std = std
        self._noisy = bool(np.any(std > 0))
        if delay not in (0, 1):
            raise ConfigError(f"sensor.delay must be 0 or 1 samples; got {delay}")
        self.delay = delay
        self.seed = seed
        self.reset()

    def reset(self) -> None:
        """Restart the noise sequence and empty the delay line."""
        self._rng = np.random.default_rng(self.seed)
        self._held: np.ndarray | None = None

    def quantize(self, q: np.ndarray) -> np.ndarray:
        """Round q [rad] to the encoder's counts (identity for an ideal sensor)."""
        if self.resolution is None:
            return q.copy()
        return np.round(q / self.resolution) * self.resolution

    def read(self, q: np.ndarray) -> np.ndarray:
        """The measurement the controller receives for true positions q [rad], shape (n,)."""
        z = q + self._rng.normal(0.0, 1.0, self.n) * self.noise_std if self._noisy else q
        z = self.quantize(z)
        if self.delay:
            out = z if self._held is None else self._held
            self._held = z
            return out
        return z
