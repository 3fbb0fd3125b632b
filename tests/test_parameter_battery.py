"""The bad-parameter battery: every public constructor and call of the library given one
wrong parameter at a time (not a number, not finite, out of range, the wrong shape or
type, a name that is not one of the choices) is refused with a ValueError that names the
parameter, raised on every rank alike and at once (never a rank left waiting in a
collective, never a run that starts). Each case builds at most a small Simulation whose
refusal comes before any solve: 1 and 2 ranks, seconds in all."""
import faulthandler
import re
import time

import numpy as np
import pytest
from mpi4py import MPI

import pfem_dolfinx as pfem

COMM = MPI.COMM_WORLD
NAN, INF = float("nan"), float("inf")
ELASTIC = dict(E=2.1e7, nu=0.3, rho=800.0)
J2 = dict(ELASTIC, yield_stress=2e5)
DP = dict(E=1e6, nu=0.3, rho=1500.0, cohesion=1e3, friction_angle=30.0)
GOOD = pfem.LinearElastic(**ELASTIC)


@pytest.fixture(autouse=True)
def watchdog():
    """A rank stuck in a collective ends the run with its traceback instead of waiting
    for the CI's timeout (mpiexec then stops the other rank)."""
    faulthandler.dump_traceback_later(120, exit=True)
    yield
    faulthandler.cancel_dump_traceback_later()


def block(name="block", spacing=0.25, material=GOOD):
    """A 1 x 0.5 m block, its bottom row fixed: 15 particles."""
    body = pfem.Body.rectangle(name, (0.0, 0.0), (1.0, 0.5), spacing, material)
    return body.fix(lambda x: x[:, 1] < 1e-9)


def simulation(dt=0.01, **options):
    return pfem.Simulation(pfem.Scene([block()]), dt=dt, progress=False, **options)


def with_body(change):
    """A Simulation of block() after change(body)."""
    def make():
        body = block()
        change(body)
        return pfem.Simulation(pfem.Scene([body]), dt=0.01, progress=False)
    return make


def stepped_body(change):
    """The first step of a Simulation of block() after change(body)."""
    def make():
        return with_body(change)().step()
    return make


def stepped(call):
    """call(sim) on a Simulation that has made one step."""
    def make():
        sim = simulation()
        sim.step()
        return call(sim)
    return make


NOT_NUMBERS = [("nan", NAN), ("inf", INF), ("str", "1.0"), ("bool", True), ("none", None),
               ("list", [1.0, 2.0])]
# the message for each: not a real number (str, bool, None, list) or not finite
NOT_NUMBER_WORDS = {"nan": "must be finite", "inf": "must be finite",
                    "str": "must be a real number", "bool": "must be a real number",
                    "none": "must be a real number", "list": "must be a real number"}


def numbers(prefix, make, name, extra=()):
    """Cases for one numeric parameter: each of NOT_NUMBERS, and `extra` (label, value,
    words) for its range."""
    cases = [(f"{prefix}-{label}", lambda v=v: make(v),
              rf"{re.escape(name)} {NOT_NUMBER_WORDS[label]}") for label, v in NOT_NUMBERS]
    cases += [(f"{prefix}-{label}", lambda v=v: make(v), words) for label, v, words in extra]
    return cases


CASES = []
# -- materials (parameters fully checked in the constructor) ----------------------------
for key, name in [("E", "E (Young's modulus)"), ("nu", "nu (Poisson ratio)"),
                  ("rho", "rho (mass density)")]:
    CASES += numbers(f"elastic-{key}", lambda v, key=key: pfem.LinearElastic(**{**ELASTIC, key: v}),
                     name)
CASES += [
    ("elastic-E-zero", lambda: pfem.LinearElastic(**{**ELASTIC, "E": 0.0}), r"E \(Young's modulus\) must be > 0 Pa"),
    ("elastic-E-negative", lambda: pfem.LinearElastic(**{**ELASTIC, "E": -1.0}), r"E \(Young's modulus\) must be > 0"),
    ("elastic-nu-half", lambda: pfem.LinearElastic(**{**ELASTIC, "nu": 0.5}), r"nu \(Poisson ratio\) must lie in \(-1, 0.5\)"),
    ("elastic-nu-minus-one", lambda: pfem.LinearElastic(**{**ELASTIC, "nu": -1.0}), r"must lie in \(-1, 0.5\)"),
    ("elastic-rho-zero", lambda: pfem.LinearElastic(**{**ELASTIC, "rho": 0.0}), r"rho \(mass density\) must be > 0 kg/m\^3"),
]
for key in ("yield_stress", "hardening", "viscosity", "rate_exponent"):
    CASES += numbers(f"j2-{key}", lambda v, key=key: pfem.J2Plastic(**{**J2, key: v}), key)
CASES += [
    ("j2-yield-zero", lambda: pfem.J2Plastic(**{**J2, "yield_stress": 0.0}), "yield_stress must be > 0 Pa"),
    ("j2-hardening-negative", lambda: pfem.J2Plastic(**J2, hardening=-1.0), "hardening must be >= 0"),
    ("j2-viscosity-negative", lambda: pfem.J2Plastic(**J2, viscosity=-1.0), "viscosity must be >= 0"),
    ("j2-rate-exponent-zero", lambda: pfem.J2Plastic(**J2, rate_exponent=0.0), "rate_exponent must be > 0"),
    ("j2-E-nan", lambda: pfem.J2Plastic(**{**J2, "E": NAN}), r"E \(Young's modulus\) must be finite"),
    ("j2-saturation-stress-only", lambda: pfem.J2Plastic(**J2, saturation_stress=3e5), "give both"),
    ("j2-saturation-rate-only", lambda: pfem.J2Plastic(**J2, saturation_rate=10.0), "give both"),
    ("j2-saturation-stress-nan", lambda: pfem.J2Plastic(**J2, saturation_stress=NAN, saturation_rate=10.0),
     "saturation_stress must be finite"),
    ("j2-saturation-stress-str", lambda: pfem.J2Plastic(**J2, saturation_stress="3e5", saturation_rate=10.0),
     "saturation_stress must be a real number"),
    ("j2-saturation-below-yield", lambda: pfem.J2Plastic(**J2, saturation_stress=1e5, saturation_rate=10.0),
     "saturation_stress must be >= yield_stress"),
    ("j2-saturation-rate-negative", lambda: pfem.J2Plastic(**J2, saturation_stress=3e5, saturation_rate=-1.0),
     "saturation_rate must be > 0"),
    ("j2-saturation-rate-zero", lambda: pfem.J2Plastic(**J2, saturation_stress=3e5, saturation_rate=0.0),
     "saturation_rate must be > 0"),
    ("j2-saturation-rate-inf", lambda: pfem.J2Plastic(**J2, saturation_stress=3e5, saturation_rate=INF),
     "saturation_rate must be finite"),
]
for key in ("cohesion", "friction_angle", "dilatancy_angle"):
    CASES += numbers(f"dp-{key}", lambda v, key=key: pfem.DruckerPrager(**{**DP, key: v}), key)
CASES += [
    ("dp-cohesion-negative", lambda: pfem.DruckerPrager(**{**DP, "cohesion": -1.0}), "cohesion must be >= 0"),
    ("dp-friction-90", lambda: pfem.DruckerPrager(**{**DP, "friction_angle": 90.0}),
     "friction_angle < 90 degrees, got friction_angle=90"),
    ("dp-friction-negative", lambda: pfem.DruckerPrager(**{**DP, "friction_angle": -5.0}),
     "0 <= dilatancy_angle <= friction_angle"),
    ("dp-dilatancy-above-friction", lambda: pfem.DruckerPrager(**DP, dilatancy_angle=35.0),
     "dilatancy_angle <= friction_angle"),
    ("dp-dilatancy-negative", lambda: pfem.DruckerPrager(**DP, dilatancy_angle=-1.0),
     "0 <= dilatancy_angle"),
    ("dp-no-strength", lambda: pfem.DruckerPrager(**{**DP, "cohesion": 0.0, "friction_angle": 0.0}),
     "has no strength"),
    ("dp-hardening-negative", lambda: pfem.DruckerPrager(**DP, hardening=-1.0), "hardening must be >= 0"),
    ("dp-viscosity-nan", lambda: pfem.DruckerPrager(**DP, viscosity=NAN), "viscosity must be finite"),
    ("dp-nu-half", lambda: pfem.DruckerPrager(**{**DP, "nu": 0.5}), r"nu \(Poisson ratio\) must lie"),
    ("rigid-rho-nan", lambda: pfem.Rigid(rho=NAN), "Rigid rho must be finite"),
    ("rigid-rho-negative", lambda: pfem.Rigid(rho=-1.0), "Rigid rho must be >= 0"),
    ("rigid-rho-str", lambda: pfem.Rigid(rho="1000"), "Rigid rho must be a real number"),
    ("rigid-E-inf", lambda: pfem.Rigid(E=INF), "Rigid E must be finite"),
    ("rigid-nu-nan", lambda: pfem.Rigid(nu=NAN), "Rigid nu must be finite"),
]
# -- contact laws ---------------------------------------------------------------------
CASES += [
    ("contact-friction-negative", lambda: pfem.Contact(friction=-0.1), "friction must be >= 0"),
    ("contact-friction-nan", lambda: pfem.Contact(friction=NAN), "friction must be finite"),
    ("contact-friction-str", lambda: pfem.Contact(friction="0.3"), "friction must be a real number"),
    ("contact-penalty-zero", lambda: pfem.Contact(penalty=0.0), "penalty must be > 0 Pa"),
    ("contact-penalty-nan", lambda: pfem.Contact(penalty=NAN), "penalty must be finite"),
    ("contact-penalty-factor-negative", lambda: pfem.Contact(penalty_factor=-1.0), "penalty_factor must be > 0"),
    ("contact-tangential-ratio-zero", lambda: pfem.Contact(tangential_ratio=0.0), "tangential_ratio must be > 0"),
    ("contact-alpha-one", lambda: pfem.Contact(alpha=1.0), "contact alpha must be > 1"),
    ("contact-alpha-nan", lambda: pfem.Contact(alpha=NAN), "contact alpha must be finite"),
    ("contact-augmentations-negative", lambda: pfem.Contact(augmentations=-1), "augmentations must be an int >= 0"),
    ("contact-augmentations-float", lambda: pfem.Contact(augmentations=1.5), "augmentations must be an int >= 0"),
    ("contact-augmentations-bool", lambda: pfem.Contact(augmentations=True), "augmentations must be an int >= 0"),
    ("contact-penetration-tolerance-zero", lambda: pfem.Contact(penetration_tolerance=0.0),
     "penetration_tolerance must be > 0"),
    ("contact-multiplier-tolerance-nan", lambda: pfem.Contact(multiplier_tolerance=NAN),
     "multiplier_tolerance must be finite"),
    ("contact-between-same-body", lambda: pfem.Scene([block("a"), block("b")]).contact_between("a", "a"),
     "contact_between needs two different bodies"),
    ("contact-between-bad-law", lambda: pfem.Scene([block("a"), block("b")]).contact_between("a", "b", friction=-1.0),
     "friction must be >= 0"),
]
# -- remeshing options ----------------------------------------------------------------
CASES += [
    ("refinement-max-edge-small", lambda: pfem.Refinement(max_edge=1.4), r"max_edge must be > sqrt 2"),
    ("refinement-max-edge-nan", lambda: pfem.Refinement(max_edge=NAN), "max_edge must be a finite number"),
    ("refinement-min-distance-zero", lambda: pfem.Refinement(min_distance=0.0), r"min_distance must be in \(0, max_edge / 2\)"),
    ("refinement-min-distance-str", lambda: pfem.Refinement(min_distance="0.5"), "min_distance must be a finite number"),
    ("refinement-min-distance-large", lambda: pfem.Refinement(max_edge=1.6, min_distance=0.7),
     "min_distance must be"),
]
# -- bodies and their clouds ----------------------------------------------------------
CASES += [
    ("body-name-empty", lambda: pfem.Body.rectangle("", (0, 0), (1, 1), 0.25, GOOD), "non-empty string name"),
    ("body-name-number", lambda: pfem.Body.rectangle(3, (0, 0), (1, 1), 0.25, GOOD), "non-empty string name"),
    ("body-material-name", lambda: pfem.Body.rectangle("b", (0, 0), (1, 1), 0.25, "steel"),
     r"material must be a pfem material \(LinearElastic, J2Plastic, DruckerPrager, Rigid\)"),
    ("body-material-none", lambda: pfem.Body.rectangle("b", (0, 0), (1, 1), 0.25, None), "material must be a pfem material"),
    ("rectangle-spacing-zero", lambda: pfem.Body.rectangle("b", (0, 0), (1, 1), 0.0, GOOD), "spacing"),
    ("rectangle-spacing-negative", lambda: pfem.Body.rectangle("b", (0, 0), (1, 1), -0.1, GOOD), "spacing"),
    ("rectangle-spacing-nan", lambda: pfem.Body.rectangle("b", (0, 0), (1, 1), NAN, GOOD), "spacing"),
    ("rectangle-spacing-str", lambda: pfem.Body.rectangle("b", (0, 0), (1, 1), "0.25", GOOD),
     "spacing must be a real number"),
    ("rectangle-size-zero", lambda: pfem.Body.rectangle("b", (0, 0), (0.0, 1), 0.25, GOOD), "size"),
    ("rectangle-size-negative", lambda: pfem.Body.rectangle("b", (0, 0), (1, -1), 0.25, GOOD), "size"),
    ("rectangle-corner-nan", lambda: pfem.Body.rectangle("b", (NAN, 0), (1, 1), 0.25, GOOD), "corner"),
    ("rectangle-spacing-larger-than-size", lambda: pfem.Body.rectangle("b", (0, 0), (1, 1), 5.0, GOOD),
     "spacing"),
    ("points-nan", lambda: pfem.Body.from_points("b", [[0, 0], [1, 0], [NAN, 1]], GOOD, spacing=0.5),
     "non-finite coordinates"),
    ("points-3d", lambda: pfem.Body.from_points("b", np.zeros((4, 3)), GOOD, spacing=0.5), r"shape \(N, 2\)"),
    ("points-two", lambda: pfem.Body.from_points("b", [[0, 0], [1, 0]], GOOD, spacing=0.5), "at least 3 particles"),
    ("points-two-default-spacing", lambda: pfem.Body.from_points("b", [[0, 0], [1, 0]], GOOD),
     "at least 3 particles"),
    ("points-spacing-per-particle-short", lambda: pfem.Body.from_points("b", [[0, 0], [1, 0], [0, 1]], GOOD,
                                                                        spacing=[0.5, 0.5]), "one per particle"),
    ("points-spacing-per-particle-negative", lambda: pfem.Body.from_points("b", [[0, 0], [1, 0], [0, 1]], GOOD,
                                                                           spacing=[0.5, -0.5, 0.5]),
     "finite positive values"),
    ("points-duplicate", lambda: pfem.Simulation(pfem.Scene([pfem.Body.from_points(
        "b", [[0, 0], [1, 0], [0, 1], [1, 0]], GOOD, spacing=1.0)]), dt=0.01, progress=False),
     r"1 duplicate point\(s\)"),
    ("disk-radius-zero", lambda: pfem.Body.disk("d", (0, 0), 0.0, 0.1, GOOD), "radius"),     # gmsh: rank 0
    ("disk-radius-nan", lambda: pfem.Body.disk("d", (0, 0), NAN, 0.1, GOOD), "radius"),
    ("disk-spacing-negative", lambda: pfem.Body.disk("d", (0, 0), 1.0, -0.1, GOOD), "spacing"),
    ("disk-center-inf", lambda: pfem.Body.disk("d", (INF, 0), 1.0, 0.1, GOOD), "center"),
    ("polygon-two-vertices", lambda: pfem.Body.polygon("p", [(0, 0), (1, 0)], 0.1, GOOD), "vertices"),
    ("polygon-vertex-nan", lambda: pfem.Body.polygon("p", [(0, 0), (1, 0), (NAN, 1)], 0.1, GOOD), "vertices"),
    ("polygon-spacing-zero", lambda: pfem.Body.polygon("p", [(0, 0), (1, 0), (0, 1)], 0.0, GOOD), "spacing"),
    ("gmsh-file-missing", lambda: pfem.Body.from_gmsh("g", "/nonexistent/model.msh", GOOD), "model.msh"),
]
# -- supports, prescribed motion, initial velocity, loads -------------------------------
CASES += [
    ("fix-float-mask", lambda: block().fix(lambda x: x[:, 0]), "must return booleans"),
    ("fix-int-mask", lambda: block().fix(lambda x: (x[:, 0] < 1e-9).astype(int)), "must return booleans"),
    ("fix-index-mask", lambda: block().fix(lambda x: np.flatnonzero(x[:, 0] < 1e-9)), "one boolean per particle"),
    ("fix-scalar-mask", lambda: block().fix(lambda x: True), "one boolean per particle"),
    ("fix-selects-nothing", lambda: block().fix(lambda x: x[:, 0] < -1.0), "selects no particle"),
    ("fix-components-z", lambda: block().fix(lambda x: x[:, 0] < 1e-9, components="z"), "components must be None"),
    ("fix-components-xy", lambda: block().fix(lambda x: x[:, 0] < 1e-9, components="xy"), "components must be None"),
    ("fix-components-2", lambda: block().fix(lambda x: x[:, 0] < 1e-9, components=2), "components must be None"),
    ("fix-components-repeated", lambda: block().fix(lambda x: x[:, 0] < 1e-9, components=(0, 0)),
     "components must be None"),
    ("fix-components-empty", lambda: block().fix(lambda x: x[:, 0] < 1e-9, components=()), "components must be None"),
    ("fix-components-bool", lambda: block().fix(lambda x: x[:, 0] < 1e-9, components=(True,)),
     "components must be None"),
    ("prescribe-no-velocity", lambda: block().prescribe(lambda x: x[:, 1] > 0.49), "prescribe needs velocity"),
    ("prescribe-velocity-tuple", lambda: block().prescribe(lambda x: x[:, 1] > 0.49, velocity=(0.0, 1.0)),
     "prescribe needs velocity=lambda t"),
    ("prescribe-returns-strings", with_body(lambda b: b.prescribe(lambda x: x[:, 1] > 0.49,
                                                                  velocity=lambda t: ("0", "1"))),
     "prescribed velocity must be 2 real numbers"),
    ("prescribe-returns-nan", with_body(lambda b: b.prescribe(lambda x: x[:, 1] > 0.49,
                                                              velocity=lambda t: (0.0, NAN))),
     "prescribed velocity must be 2 finite numbers"),
    ("prescribe-returns-three", with_body(lambda b: b.prescribe(lambda x: x[:, 1] > 0.49,
                                                                velocity=lambda t: (0.0, 1.0, 2.0))),
     "prescribed velocity must be 2 finite numbers"),
    ("fixed-and-prescribed", with_body(lambda b: b.prescribe(lambda x: x[:, 0] < 1e-9,
                                                             velocity=lambda t: (0.0, 0.1))),
     r"particle\(s\) are both fixed \(fix\) and prescribed"),
    ("prescribed-twice", with_body(lambda b: (
        b.prescribe(lambda x: x[:, 1] > 0.49, velocity=lambda t: (0, 1)),
        b.prescribe(lambda x: (x[:, 0] > 0.99) & (x[:, 1] > 0.1), velocity=lambda t: (1, 0)))),
     r"prescribed by two prescribe\(velocity=...\) calls"),
    ("set-velocity-nan", lambda: block().set_velocity((NAN, 0.0)), "initial velocity must be 2 finite numbers"),
    ("set-velocity-three", lambda: block().set_velocity((1.0, 0.0, 0.0)), "initial velocity must be 2 finite numbers"),
    ("set-velocity-str", lambda: block().set_velocity(("1", 0.0)), "initial velocity must be 2 real numbers"),
    ("set-velocity-float-mask", lambda: block().set_velocity((1.0, 0.0), lambda x: x[:, 0]), "must return booleans"),
    ("traction-one-particle", lambda: block().traction(lambda x: (x[:, 0] > 0.99) & (x[:, 1] > 0.49), (0, -1)),
     "selects one particle"),
    ("traction-float-mask", lambda: block().traction(lambda x: x[:, 1], (0, -1)), "must return booleans"),
    ("traction-no-segment", with_body(lambda b: b.traction(lambda x: np.abs(x[:, 0] - 0.5) < 1e-9, (0.0, -1.0))),
     r"the traction \(load 0 of the body\) selects no boundary segment"),
    ("traction-value-nan", lambda: block().traction(lambda x: x[:, 1] > 0.49, (0.0, NAN)),
     "body 'block': traction value must be 2 finite numbers"),
    ("traction-value-str", lambda: block().traction(lambda x: x[:, 1] > 0.49, ("0", "-1")),
     "body 'block': traction value must be 2 real numbers"),
    ("traction-value-scalar", lambda: block().traction(lambda x: x[:, 1] > 0.49, 1.0),
     "body 'block': traction value must be 2 finite numbers"),
    ("pressure-value-nan", lambda: block().pressure(lambda x: x[:, 1] > 0.49, NAN),
     "body 'block': pressure value must be finite"),
    ("pressure-value-pair", lambda: block().pressure(lambda x: x[:, 1] > 0.49, (1.0, 2.0)),
     "body 'block': pressure value must be a real number"),
    ("traction-function-nan", stepped_body(lambda b: b.traction(lambda x: x[:, 1] > 0.49,
                                                                lambda t: (0.0, NAN * t))),
     "traction value must be 2 finite numbers"),
    ("pressure-function-str", stepped_body(lambda b: b.pressure(lambda x: x[:, 1] > 0.49,
                                                                lambda t: "1e3")),
     "pressure value must be a real number"),
    ("load-on-rigid", lambda: pfem.Simulation(pfem.Scene([block(), pfem.Body.rectangle(
        "platen", (0.0, 1.0), (1.0, 0.5), 0.25, pfem.Rigid()).traction(lambda x: x[:, 1] > 1.49, (0, -1))]),
        dt=0.01, progress=False), "is rigid: its traction"),
    ("rigid-partly-prescribed", lambda: pfem.Simulation(pfem.Scene([block(), pfem.Body.rectangle(
        "platen", (0.0, 1.0), (1.0, 0.5), 0.25, pfem.Rigid()).prescribe(lambda x: x[:, 1] > 1.49,
                                                                         velocity=lambda t: (0, -1))]),
        dt=0.01, progress=False), "prescribe one velocity for all its particles"),
]
# -- scenes ---------------------------------------------------------------------------
CASES += [
    ("scene-empty", lambda: pfem.Scene([]), "non-empty list of pfem.Body"),
    ("scene-not-bodies", lambda: pfem.Scene(["block"]), "non-empty list of pfem.Body"),
    ("scene-duplicate-names", lambda: pfem.Scene([block(), block()]), r"body names must be unique; repeated: \['block'\]"),
    ("scene-gravity-nan", lambda: pfem.Scene([block()], gravity=(0.0, NAN)), "gravity must be 2 finite numbers"),
    ("scene-gravity-three", lambda: pfem.Scene([block()], gravity=(0.0, -9.81, 0.0)), "gravity must be 2 finite numbers"),
    ("scene-gravity-str", lambda: pfem.Scene([block()], gravity=("0", "-9.81")), "gravity must be 2 real numbers"),
    ("scene-gravity-scalar", lambda: pfem.Scene([block()], gravity=-9.81), "gravity must be 2 finite numbers"),
    ("scene-contact-not-contact", lambda: pfem.Scene([block()], contact=0.3), "contact must be a pfem.Contact"),
    ("scene-unknown-body", lambda: pfem.Scene([block("a"), block("b")]).contact_between("a", "c"), "'c'"),
    ("scene-overlap", lambda: pfem.Simulation(pfem.Scene([block("a"), pfem.Body.rectangle(
        "b", (0.3, 0.2), (1.0, 1.0), 0.25, GOOD)]), dt=0.01, progress=False), "overlap"),
]
# -- the Simulation's options -----------------------------------------------------------
CASES += numbers("sim-dt", lambda v: simulation(dt=v), "dt")
CASES += [
    ("sim-dt-zero", lambda: simulation(dt=0.0), "dt must be > 0 s"),
    ("sim-dt-negative", lambda: simulation(dt=-0.01), "dt must be > 0 s"),
    ("sim-alpha-one", lambda: simulation(alpha=1.0), "alpha must be > 1"),
    ("sim-alpha-nan", lambda: simulation(alpha=NAN), "alpha must be finite"),
    ("sim-alpha-str", lambda: simulation(alpha="1.3"), "alpha must be a real number"),
    ("sim-beta-zero", lambda: simulation(beta=0.0), "Newmark needs 0 < beta <= 0.5"),
    ("sim-beta-nan", lambda: simulation(beta=NAN), "beta must be finite"),
    ("sim-gamma-above-one", lambda: simulation(gamma=1.5), "Newmark needs 0 < beta <= 0.5 and 0 <= gamma <= 1"),
    ("sim-gamma-nan", lambda: simulation(gamma=NAN), "gamma must be finite"),
    ("sim-rho-inf-above-one", lambda: simulation(rho_inf=1.5), r"rho_inf must be in \[0, 1\]"),
    ("sim-rho-inf-negative", lambda: simulation(rho_inf=-0.5), r"rho_inf must be in \[0, 1\]"),
    ("sim-rho-inf-nan", lambda: simulation(rho_inf=NAN), "rho_inf"),
    ("sim-rho-inf-and-beta", lambda: simulation(rho_inf=0.8, beta=0.25), "both choose the time integrator"),
    ("sim-remesh-name", lambda: simulation(remesh="sometimes"), "remesh"),
    ("sim-remesh-interval-zero", lambda: simulation(remesh_interval=0),
     "remesh_interval must be a whole number >= 1"),
    ("sim-remesh-interval-float", lambda: simulation(remesh_interval=2.5),
     r"remesh_interval must be a whole number >= 0 .*got 2.5"),
    ("sim-remesh-interval-str", lambda: simulation(remesh_interval="10"),
     r"remesh_interval must be a whole number >= 0 .*got '10'"),
    ("sim-transfer-name", lambda: simulation(transfer="copy"), "transfer must be one of"),
    ("sim-smoothing-name", lambda: simulation(smoothing="none!"), "smoothing must be one of"),
    ("sim-formulation-name", lambda: simulation(formulation="mixed!"), "formulation"),
    ("sim-max-retries-negative", lambda: simulation(max_retries=-1), r"max_retries must be a whole number >= 0"),
    ("sim-max-retries-float", lambda: simulation(max_retries=1.5), r"max_retries must be a whole number >= 0"),
    ("sim-max-retries-str", lambda: simulation(max_retries="4"), r"max_retries must be a whole number >= 0"),
    ("sim-min-dt-zero", lambda: simulation(min_dt=0.0), "min_dt must be > 0 s"),
    ("sim-min-dt-nan", lambda: simulation(min_dt=NAN), "min_dt must be finite"),
    ("sim-checkpoint-every-half", lambda: simulation(checkpoint_every=0.5, checkpoint_dir="cp"),
     r"checkpoint_every must be a whole number >= 0"),
    ("sim-checkpoint-every-negative", lambda: simulation(checkpoint_every=-1, checkpoint_dir="cp"),
     r"checkpoint_every must be a whole number >= 0"),
    ("sim-checkpoint-every-bool", lambda: simulation(checkpoint_every=True, checkpoint_dir="cp"),
     r"checkpoint_every must be a whole number >= 0"),
    ("sim-checkpoint-without-folder", lambda: simulation(checkpoint_every=2), "needs a checkpoint_dir"),
    ("sim-refine-name", lambda: simulation(refine="yes"), "refine must be None or a pfem.Refinement"),
    ("sim-coincident-large", lambda: simulation(coincident_distance=0.5), r"coincident_distance must be in \[0, 0.25\]"),
    ("sim-coincident-negative", lambda: simulation(coincident_distance=-0.1), r"coincident_distance must be in"),
    ("sim-coincident-nan", lambda: simulation(coincident_distance=NAN), "coincident_distance must be finite"),
    ("sim-scene-not-scene", lambda: pfem.Simulation([block()], dt=0.01, progress=False),
     r"scene must be a pfem.Scene\(\[bodies\], gravity=...\), got a list"),
    ("sim-body-material-replaced", lambda: pfem.Simulation(pfem.Scene([_replaced_material()]), dt=0.01,
                                                           progress=False),
     r"body 'block': material must be a pfem material"),
    ("sim-spacing-too-small", lambda: pfem.Simulation(pfem.Scene([pfem.Body.from_points(
        "b", pfem.Body.rectangle("r", (0, 0), (1, 0.5), 0.1, GOOD).points, GOOD, spacing=0.02)]),
        dt=0.01, progress=False), "its first alpha shape has no cell"),
]
# -- calls on a simulation ------------------------------------------------------------
CASES += [
    ("run-t-end-nan", stepped(lambda sim: sim.run(NAN)), "t_end must be finite"),
    ("run-t-end-str", stepped(lambda sim: sim.run("1.0")), "t_end must be a real number"),
    ("run-t-end-past", stepped(lambda sim: sim.run(0.005)), r"t_end is before the current time t=0.01 s"),
    ("positions-unknown-body", lambda: simulation().positions("bar"), "unknown body 'bar'"),
    ("restart-missing", lambda: simulation().restart("/nonexistent/checkpoint.pkl"), "cannot read checkpoint"),
    ("restart-not-a-checkpoint", lambda: simulation().restart(__file__), "is not a pfem-dolfinx checkpoint"),
    ("output-every-zero", lambda: pfem.Output("out_battery", every=0), "every must be an integer >= 1"),
    ("output-every-float", lambda: pfem.Output("out_battery", every=1.5), "every must be an integer >= 1"),
    ("output-every-str", lambda: pfem.Output("out_battery", every="2"), "every must be an integer >= 1"),
    ("output-folder-none", lambda: pfem.Output(None), "folder must be a path"),
    ("output-append-str", lambda: pfem.Output("out_battery", append="yes"), "append must be True or False"),
]


def _replaced_material():
    body = block()
    body.material = "steel"
    return body


def refused_everywhere(make) -> str:
    """make() must raise a ValueError on every rank, the same message, within 10 s."""
    start, message = time.perf_counter(), None
    try:
        made = make()
    except ValueError as exc:
        message = str(exc)
    else:
        message = None
        if isinstance(made, pfem.Simulation):
            made.close()
    elapsed = COMM.allreduce(time.perf_counter() - start, op=MPI.MAX)
    messages = COMM.allgather(message)
    assert None not in messages, f"accepted on rank(s) {[r for r, m in enumerate(messages) if m is None]}"
    assert len(set(messages)) == 1, f"different messages on the ranks: {messages}"
    assert elapsed < 10.0, f"{elapsed:.1f} s to refuse"
    return message


def test_the_battery_is_whole():
    """Every case has its own name, and the battery holds at least the 148 cases it was
    first run with."""
    names = [name for name, _, _ in CASES]
    assert len(set(names)) == len(names), sorted(n for n in names if names.count(n) > 1)
    assert len(CASES) >= 148, len(CASES)


@pytest.mark.parametrize("make, words", [case[1:] for case in CASES], ids=[case[0] for case in CASES])
def test_a_bad_parameter_is_refused_on_every_rank(make, words, tmp_path, monkeypatch):
    monkeypatch.chdir(COMM.bcast(tmp_path, root=0))     # Output folders go there
    message = refused_everywhere(make)
    assert re.search(words, message), message
