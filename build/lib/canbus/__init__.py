"""canbus package."""
