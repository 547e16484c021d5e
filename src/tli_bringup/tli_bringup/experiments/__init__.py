"""The paper's experiments, run through the real TLI node graph."""
