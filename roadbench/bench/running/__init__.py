"""Running estimates: the estimator contract and plugins, the isolated worker and its fork
server, the bubblewrap sandbox and its wire format, the runner, the online track, the
results store, scoring and the anchor rows. Nothing here imports
:mod:`roadbench.bench.reporting`."""
