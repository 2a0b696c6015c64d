"""The V2X-Sim-style multi-agent dataset: nuScenes-format writer, devkit-style reader, CLI."""

from v2xsim.reader import AgentBox, V2XSim

__all__ = ["AgentBox", "V2XSim"]
