"""The V2X-Sim-style multi-agent dataset: nuScenes-format writer, devkit-style reader, CLI."""
