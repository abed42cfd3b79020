<?xml version="1.0"?>
<package format="2">
  <name>pmaf_drake_models</name>
  <version>0.1.0</version>
  <description>Model files of pmaf_drake: a primitive-geometry Franka Panda with a simple hand,
    table, tray, cup, landing surface and the dual-arm model directives.</description>
  <maintainer email="pmaf-drake@example.invalid">pmaf-drake developers</maintainer>
  <license>BSD-3-Clause</license>
</package>
