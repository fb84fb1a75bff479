"""One APIRouter per resource: frames, bakes, scenes, health (with stats and metrics)."""
