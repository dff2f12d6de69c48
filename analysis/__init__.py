"""Stability analysis and gain design of guidance virtual fixtures.

Most names load on first use (PEP 562): importing :mod:`analysis` (every
command-line program does) imports the exact stable sets and the margins
now, and the gain maps, sweeps, certificates, validation and the rest when
one of their names is first used, so that a program pays the start-up time
of what it uses only.  ``analysis.margins`` stays the function.
"""

# exact stable sets and margins, used by most programs: loaded now (this
# also keeps ``analysis.margins`` the function, not the module)
from .stability import (  # noqa: E402
    Crossing,
    StabilityWarning,
    StableKdBatch,
    StableSet,
    stable_intervals,
    stable_kd_intervals,
    stable_kd_intervals_batch,
)
from .margins import (  # noqa: E402
    Margins,
    margins,
    nyquist_frequency_gain_margin,
    nyquist_gain_margin,
)
# passivity of the hand port (numpy only at import): loaded now so that
# ``analysis.passivity`` stays the function, not the module
from .passivity import (  # noqa: E402
    HandPort,
    Passivity,
    hand_port,
    passivity,
    port_response,
)

#: The other public names, loaded on first use: module -> names.
_LAZY = {
    "rootlocus": (
        "RootLocus", "kd_root_locus", "plot_root_locus",
    ),
    # gain maps, margin gate, sweeps (analysis/gainmap.py, gate/, sweep.py)
    "gainmap": (
        "GainMap", "gain_map", "loop_spectral_radius", "plot_gain_map", "save_gain_map",
    ),
    "gate": (
        "DesignFileError", "MarginCheck", "Requirements", "assert_margins", "check_design",
        "load_designs",
    ),
    "sweep": (
        "HumanPopulation", "MonteCarloResult", "SerialExecutor", "map_chunks",
        "monte_carlo_human", "simulate_sweep",
    ),
    # certified stability decisions over sampled points (analysis/popstab.py)
    "popstab": (
        "StabilityDecision", "decide_stability",
    ),
    # stable k_d sets over operator boxes (analysis/robust.py)
    "robust": (
        "RobustMargins", "robust_margins", "robust_stable_kd",
    ),
    # robust LMI certificates and gain design (analysis/lmi/, tickwise.py, design/)
    "lmi": (
        "BernsteinPolytope", "CertifiedKdMax", "LyapunovCertificate", "LyapunovCheck",
        "RobustCertificate", "bernstein_polytope", "certified_kd_max", "certify_box",
        "check_lyapunov", "common_lyapunov", "plant_polytope", "poly_lyapunov",
    ),
    "tickwise": (
        "TickFamily", "check_periodic", "periodic_lyapunov", "tick_family",
    ),
    "design": (
        "ForceSchedule", "KdDesign", "kd_schedule", "recommend_kd",
    ),
    # recommend_kd over an operator box (analysis/boxdesign.py)
    "boxdesign": (
        "RobustKdDesign", "robust_recommend_kd",
    ),
    # controller settings as design variables (analysis/controller_design.py)
    "controller_design": (
        "ControllerDesign", "lag_magnitude", "recommend_controller",
    ),
    # the transparency trade-off over the elements (analysis/tradeoff.py)
    "tradeoff": (
        "ControllerTradeoff", "controller_tradeoff", "plot_controller_tradeoff",
    ),
    # exact positive-real test of a port, KYP LMI (analysis/kyp.py)
    "kyp": (
        "CircleTest", "circle_test", "kyp_damping_margin",
    ),
    # validation against the simulator (the package analysis/validate/)
    "validate": (
        "CaseValidation", "ValidationCase", "ValidationResult", "classify_growth",
        "validate_boundaries", "validation_cases", "write_validation_csv",
        "read_validation_csv",
    ),
    # a user's own python-control loop (analysis/loops.py)
    "loops": (
        "FamilyCertificate", "LoopMargins", "LoopRootLocus", "certify_family",
        "family_gain_intervals", "loop_gain_intervals", "loop_margins", "loop_root_locus",
    ),
    # m x m loops: coupled fixtures, MIMO margins (analysis/mimo.py)
    "mimo": (
        "DiskMargin", "MimoMargins", "disk_margin", "fixture_mimo_margins",
        "fixture_mimo_stable_kd_intervals", "loop_at_a_time", "mimo_gain_intervals",
        "mimo_margins",
    ),
    # common-perturbation margins of m x m loops (analysis/mimo_common.py)
    "mimo_common": ("CommonMargins", "common_phase_margin"),
    # Floquet stability along periodic curves (analysis/floquet.py)
    "floquet": (
        "PeriodicCurve", "circle_curve", "floquet_exponent", "periodic_stable_kd_intervals",
        "sine_curve", "sine_floquet_boundary",
    ),
    # the simulator's own periodic orbit (analysis/orbit_floquet.py; the
    # boundary search in analysis/orbit_search.py)
    "orbit_search": (
        "circle_orbit_boundary", "orbit_boundary", "sine_orbit_boundary",
    ),
    # the transverse Lyapunov exponent along the simulator's trajectory
    # (analysis/orbit_lyapunov.py)
    "orbit_lyapunov": (
        "LyapunovBoundary", "TransverseLyapunov", "lyapunov_boundary", "transverse_lyapunov",
    ),
    # a simulation run beside its linear analysis (analysis/runcheck.py)
    "runcheck": (
        "RunCheck", "check_run",
    ),
    # certified designs against operators of their class in the simulator
    # (analysis/operator_validation.py)
    "operator_validation": (
        "OperatorValidation", "validate_box", "validate_passive",
    ),
}

__all__ = [
    "Crossing", "StabilityWarning", "StableKdBatch", "StableSet", "stable_intervals",
    "stable_kd_intervals", "stable_kd_intervals_batch",
    "Margins", "margins", "nyquist_frequency_gain_margin", "nyquist_gain_margin",
    "HandPort", "Passivity", "hand_port", "passivity", "port_response",
]
__all__ += [name for names in _LAZY.values() for name in names]

_MODULE_OF = {name: mod for mod, names in _LAZY.items() for name in names}


def __getattr__(name):
    """Load a lazy public name on first access (PEP 562)."""
    mod = _MODULE_OF.get(name)
    if mod is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    import importlib

    value = getattr(importlib.import_module(f".{mod}", __name__), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(__all__))
