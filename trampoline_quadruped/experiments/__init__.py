"""The paper's experiments through the node graph: catalog (data) and runner."""
