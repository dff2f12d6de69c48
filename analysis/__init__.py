"""Stability analysis and gain design of guidance virtual fixtures."""

__all__ = []

# exact stable sets, margins and root locus (issue 5)
from .stability import (  # noqa: E402
    Crossing,
    StabilityWarning,
    StableKdBatch,
    StableSet,
    stable_intervals,
    stable_kd_intervals,
    stable_kd_intervals_batch,
)
from .margins import Margins, margins, nyquist_gain_margin  # noqa: E402
from .rootlocus import RootLocus, kd_root_locus, plot_root_locus  # noqa: E402

__all__ += [
    "Crossing",
    "StabilityWarning",
    "StableKdBatch",
    "StableSet",
    "stable_intervals",
    "stable_kd_intervals",
    "stable_kd_intervals_batch",
    "Margins",
    "margins",
    "nyquist_gain_margin",
    "RootLocus",
    "kd_root_locus",
    "plot_root_locus",
]

# gain maps, margin gate, sweeps (analysis/gainmap.py, gate.py, sweep.py)
from .gainmap import (  # noqa: E402
    GainMap,
    gain_map,
    loop_spectral_radius,
    plot_gain_map,
    save_gain_map,
)
from .gate import (  # noqa: E402
    DesignFileError,
    MarginCheck,
    Requirements,
    assert_margins,
    check_design,
    load_designs,
)
from .sweep import (  # noqa: E402
    HumanPopulation,
    MonteCarloResult,
    SerialExecutor,
    map_chunks,
    monte_carlo_human,
    simulate_sweep,
)

__all__ += [
    "GainMap", "gain_map", "loop_spectral_radius", "plot_gain_map", "save_gain_map",
    "DesignFileError", "MarginCheck", "Requirements", "assert_margins", "check_design",
    "load_designs",
    "HumanPopulation", "MonteCarloResult", "SerialExecutor", "map_chunks",
    "monte_carlo_human", "simulate_sweep",
]

# robust LMI certificates and gain design (analysis/lmi.py, tickwise.py, design.py)
from .lmi import (  # noqa: E402
    BernsteinPolytope,
    CertifiedKdMax,
    LyapunovCertificate,
    LyapunovCheck,
    RobustCertificate,
    bernstein_polytope,
    certified_kd_max,
    certify_box,
    check_lyapunov,
    common_lyapunov,
    plant_polytope,
    poly_lyapunov,
)
from .tickwise import (  # noqa: E402
    TickFamily,
    check_periodic,
    periodic_lyapunov,
    tick_family,
)
from .design import (  # noqa: E402
    ForceSchedule,
    KdDesign,
    kd_schedule,
    recommend_kd,
)

__all__ += [
    "BernsteinPolytope", "CertifiedKdMax", "LyapunovCertificate", "LyapunovCheck",
    "RobustCertificate", "bernstein_polytope", "certified_kd_max", "certify_box",
    "check_lyapunov", "common_lyapunov", "plant_polytope", "poly_lyapunov",
    "TickFamily", "check_periodic", "periodic_lyapunov", "tick_family",
    "ForceSchedule", "KdDesign", "kd_schedule", "recommend_kd",
]

# validation against the simulator (analysis/validate.py)
from .validate import (  # noqa: E402
    CaseValidation,
    ValidationCase,
    ValidationResult,
    classify_growth,
    validate_boundaries,
    validation_cases,
    write_validation_csv,
)

__all__ += [
    "CaseValidation", "ValidationCase", "ValidationResult", "classify_growth",
    "validate_boundaries", "validation_cases", "write_validation_csv",
]

# a user's own python-control loop (analysis/loops.py)
from .loops import (  # noqa: E402
    FamilyCertificate,
    LoopMargins,
    LoopRootLocus,
    certify_family,
    family_gain_intervals,
    loop_gain_intervals,
    loop_margins,
    loop_root_locus,
)

__all__ += ["FamilyCertificate", "LoopMargins", "LoopRootLocus", "certify_family",
            "family_gain_intervals", "loop_gain_intervals",
            "loop_margins", "loop_root_locus"]

# a simulation run beside its linear analysis (analysis/runcheck.py)
from .runcheck import RunCheck, check_run  # noqa: E402

__all__ += ["RunCheck", "check_run"]
