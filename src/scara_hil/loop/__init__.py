"""The control loop: owns time; the controller stays pure, the device owns the bus."""
