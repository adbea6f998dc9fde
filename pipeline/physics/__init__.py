"""Pure functions on arrays: attitude, hydrostatics, Fourier fit, forces, flow model, sensors.

Nothing here touches files. Every function is vectorised over samples (leading axis T) and is
shared by the pipeline (which inverts the physics) and the simulators (which run it forwards),
so there is one model of the hull in the code.
"""
