"""Wind inputs: mean wind plus deterministic gusts (harmonics, user time series).

Stochastic turbulent fields (spectra, coherence, spectral representation) arrive with the buffeting
issue and plug into the same :class:`AbstractWind` interface.
"""

from .deterministic import AbstractWind, HarmonicWind, SteadyWind, TimeSeriesWind

__all__ = ["AbstractWind", "HarmonicWind", "SteadyWind", "TimeSeriesWind"]
