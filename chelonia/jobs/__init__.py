"""The jobs: designs registered, learning runs and evaluations (local pools, Dask), the environment registry,
the robot, policies as files, co-design studies. Imports fabricate, store and model."""
