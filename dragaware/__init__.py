"""dragaware."""
