"""trailer-twin: the MuJoCo digital twin of an Ackermann vehicle towing a trailer."""

TRAILERS: tuple[str, ...] = ("platform_trolley", "flight_case", "suitcase", "storage_box")
TERRAINS: tuple[str, ...] = ("flat", "bumpy")

__all__ = ["TRAILERS", "TERRAINS"]
