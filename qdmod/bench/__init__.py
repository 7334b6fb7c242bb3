"""The benchmark suite: the paper's experiments (``qdmod bench paper``) and the
performance suite (``qdmod bench perf``)."""
