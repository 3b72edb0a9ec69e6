"""pneuma-tune: gain search for the PID and cooperative controllers, resumable studies,
the paper comparison. See ``pneuma-tune --help`` and README.md."""
