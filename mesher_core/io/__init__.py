"""STUB: replaced by the writers."""
FORMATS: dict = {}
def format_for_path(path): raise NotImplementedError
def write_mesh(mesh, target, fmt=None): raise NotImplementedError
