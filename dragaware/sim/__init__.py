"""The simulator: the closed loop (what flies), its 10 ms step as one CasADi function, and the batched flyers."""
