"""The laws on robots: real-time controllers, a robot + camera emulator and bag recording over ROS 2's wire.

A layer of its own: it imports the model (the laws, :class:`~unimarch.model.agent.RobotAgent`), the
simulation's testbed parameters, results and metrics, the scenario and the study's rendering, and nothing
imports it. The DDS, rosbag2 and MCAP packages come from the optional ``[live]`` extra and are imported only
inside the functions that need them (``unimarch live ...`` without the extra exits 2 naming it).

Modules
-------
* :mod:`.cdr` -- the ROS 2 messages, their classic-CDR bytes, type names and RIHS01 hashes (no dependencies)
* :mod:`.idl`, :mod:`.transport` -- cyclonedds types, participant, QoS, raw writers and readers
* :mod:`.settings` -- the scenario's ``[live]`` section (topic templates, types, QoS, timeouts)
* :mod:`.agents` -- the hosted robots' laws, each from its own signals only (compiled per robot by default)
* :mod:`.controller`, :mod:`.emulator`, :mod:`.recorder` -- the three kinds of process
* :mod:`.session` -- ``unimarch live run``: start, supervise and stop them; fault injection
* :mod:`.bag`, :mod:`.score` -- a recorded bag back to a :class:`~unimarch.sim.result.SimulationResult`
* :mod:`.clock`, :mod:`.netns` -- deadlines; private network namespaces for tests and demos
"""
