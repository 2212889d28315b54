"""Wind inputs: mean wind plus deterministic gusts (harmonics, user time series), turbulence spectra
and coherence, multi-point stochastic fields (spectral representation) and LF/HF band splitting.

Every wind plugs into the same :class:`AbstractWind` interface: it defines ``components(t)`` and its
``evaluate(t)`` returns a :class:`~jaxaero.kinematics.WindSample` with the exact rates (u̇, v̇, ẇ) by
forward-mode AD in t.  Stochastic fields are generated as :class:`TimeSeriesWind` records by
:class:`SpectralRepresentation`, band-split records by :func:`split_wind`, so they carry rates too;
:class:`StreamingTurbulence` generates the same kind of field block by block inside an ensemble's scan.
"""

from .coherence import (
    AbstractCoherence,
    DavenportCoherence,
    ExponentialCoherence,
    coherence_matrix,
    davenport_coherence,
    exponential_coherence,
    node_positions,
)
from .deterministic import AbstractWind, HarmonicWind, SteadyWind, TimeSeriesWind
from .filters import band_split, cutoff_from_reduced_velocity, lowpass_transfer, split_wind
from .spectra import (
    C22_TABLE1,
    AbstractSpectrum,
    ComponentSpectra,
    KaimalSpectrum,
    N400Spectrum,
    VonKarmanSpectrum,
    kaimal_psd_hz,
    n400_psd_hz,
    one_sided_hz_to_two_sided_omega,
    two_sided_omega_to_one_sided_hz,
    von_karman_psd_hz,
)
from .stochastic import SpectralRepresentation, factorise_psd_matrix
from .streaming import StreamingTurbulence

__all__ = [
    "AbstractWind",
    "HarmonicWind",
    "SteadyWind",
    "TimeSeriesWind",
    "AbstractSpectrum",
    "VonKarmanSpectrum",
    "KaimalSpectrum",
    "N400Spectrum",
    "ComponentSpectra",
    "C22_TABLE1",
    "von_karman_psd_hz",
    "kaimal_psd_hz",
    "n400_psd_hz",
    "one_sided_hz_to_two_sided_omega",
    "two_sided_omega_to_one_sided_hz",
    "AbstractCoherence",
    "DavenportCoherence",
    "ExponentialCoherence",
    "davenport_coherence",
    "exponential_coherence",
    "coherence_matrix",
    "node_positions",
    "SpectralRepresentation",
    "StreamingTurbulence",
    "factorise_psd_matrix",
    "band_split",
    "split_wind",
    "cutoff_from_reduced_velocity",
    "lowpass_transfer",
]
