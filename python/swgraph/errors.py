"""Errors that say where: graph file and line, node, port or parameter, frame."""


class GraphError(Exception):
    """A problem with a graph or its inputs, reported as one line."""

    def __init__(self, message, node=None, port=None, frame=None, file=None, line=None):
        message = " ".join(str(message).splitlines())  # one line, whatever it quotes (a value, a library's text)
        super().__init__(message)
        self.message = message
        self.node = node
        self.port = port
        self.frame = frame
        self.file = file
        self.line = line

    def located(self, file=None, line=None, node_type=None, port_kind=None):
        """A copy that also names the graph file and line, the node's type and what the port is."""
        err = GraphError(self.message, self.node, self.port, self.frame,
                         file or self.file, line or self.line)
        err.node_type = node_type or getattr(self, "node_type", None)
        err.port_kind = port_kind or getattr(self, "port_kind", None)
        return err

    def __str__(self):
        head = ""
        if self.file:
            head = f"{self.file}:{self.line}: " if self.line else f"{self.file}: "
        where = []
        if self.node:
            node_type = getattr(self, "node_type", None)
            where.append(f"node '{self.node}'" + (f" ({node_type})" if node_type else ""))
        if self.port:
            kind = getattr(self, "port_kind", None)
            where.append(f"{kind} '{self.port}'" if kind else f"'{self.port}'")
        if self.frame is not None:
            where.append(f"frame {self.frame}")
        return head + (", ".join(where) + ": " if where else "") + self.message


class NotComputed(GraphError):
    """A value asked for from the cache alone (Graph.value(..., cached_only=True)) that is not there yet."""
