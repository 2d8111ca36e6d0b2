"""Links from the host to the things it talks to (drones, glove), one module or package each."""
