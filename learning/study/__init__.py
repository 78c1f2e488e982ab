"""The study machinery: a session (Algorithm 1 with one subject), the experiment over
boards x methods x subjects, its engines (local processes, a Ray cluster), sweeps,
metrics, pooling over seeds, figures and the study folder."""
