"""Reflection probes: their GPU system (targets, schedules, bounces) and selection (which probes shade which item)."""
