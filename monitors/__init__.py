"""Rule-based OMF monitors (analytical-redundancy residual, amplitude per frequency band, force-fight,
spectral). Not implemented yet: they come with the monitor/benchmark issue, on top of the
Gymnasium environments. Importing this package today gives nothing to run."""
