"""MAVLink 2 transport for the companion: an asyncio endpoint on pymavlink's sans-IO codec."""
