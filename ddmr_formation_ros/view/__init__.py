"""Live view: the graph's topics served to Foxglove clients over a WebSocket (Foxglove SDK).

``address`` parses ``[[HOST:]PORT]`` without ROS; ``node`` is the rclpy node that bridges
every topic of the domain to a Foxglove SDK server; ``process`` runs it beside a graph.
"""
