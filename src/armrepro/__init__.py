"""armrepro: reproduction of Crowder, Abreu & Kirsch (IEEE TNSRE 2021), HER for a 6-muscle arm."""

__version__ = "0.1.0"
