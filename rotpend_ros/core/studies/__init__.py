"""In-process studies on top of the config: closed loop, metrics, Monte Carlo, analysis."""
