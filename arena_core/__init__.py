"""The penalty game core: field, robots, sensing, referee. No network, no clock."""
