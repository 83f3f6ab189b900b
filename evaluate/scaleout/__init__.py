"""How it scales: declared campaigns, sharded and resumable (``campaign``), the local process pool
and Ray backends (``backends``), Ray Tune over monitor thresholds (``ray_tune``), and the soak of
random flights at the edges (``soak``). docs/scaleout.md."""
