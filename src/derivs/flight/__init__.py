"""Free flight: the body's longitudinal equations of motion coupled with the
flapping wings' aerodynamics, open and closed loop (docs/free-flight.md).

Parts, each a module:

* :mod:`~derivs.flight.body`: the nonlinear rigid-body equations in body
  axes and the predictor–corrector that couples them with the flow;
* :mod:`~derivs.flight.control`: the controls as smooth signals, and the
  per-wing-beat state feedback c = K x of a design;
* :mod:`~derivs.flight.models`: the wings' instantaneous loads from the
  analytic stand-in, the quasi-steady model or the CFD;
* :mod:`~derivs.flight.linear`: the linear model's prediction of the same
  flight and the fit of growth rate and period to a simulated one;
* :mod:`~derivs.flight.simulate`: the simulation loop, progress and
  checkpoints (:func:`simulate`);
* :mod:`~derivs.flight.simfile`: the simulation file (HDF5);
* :mod:`~derivs.flight.figures`: the figures.
"""

from derivs.flight.body import RigidBody
from derivs.flight.simulate import FlightResult, FlightSettings, fly

__all__ = ["RigidBody", "FlightSettings", "FlightResult", "fly"]
