"""The Qualisys QTM real-time protocol: the client the live source uses and an emulator of a QTM server."""
