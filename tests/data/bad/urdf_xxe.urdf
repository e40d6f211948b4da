<?xml version="1.0"?>
<!-- An external entity (XXE): a parser that expands it would read a local file or open a URL. -->
<!DOCTYPE robot [
 <!ENTITY secret SYSTEM "file:///etc/passwd">
 <!ENTITY remote SYSTEM "http://example.invalid/robot.xml">
]>
<robot name="xxe"><link name="base_link"><visual><geometry><box size="&secret;"/></geometry></visual></link>&remote;</robot>
