"""From a human face to every character's rig (paper sections 4.2 to 4.2.2): the stages that train the SCNN,
the f-CNN, the 3D-CNN and the C-MLPs on top of the HCNN, their export, and the transfer they make."""
