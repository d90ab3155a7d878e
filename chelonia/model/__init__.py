"""The design model, at the bottom of the application: the spec and its parameters (spec, params), then the
geometry derived from a design (hinges, arm, plan, body), its validation (validate), the simulator's morphology and
the design loads. Imports no other room of chelonia."""
