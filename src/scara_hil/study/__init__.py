"""Studies over many simulations: grids of configuration keys, run locally or on Ray."""
