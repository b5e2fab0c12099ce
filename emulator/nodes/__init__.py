"""The emulator's bus nodes: the plant (the tick contract around the physics) and the scripted
current-command source (the controller's stand-in for plant-alone runs)."""
