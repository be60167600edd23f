"""The arm for viewers: its URDF, and a Foxglove layout for the logs and the live view."""
