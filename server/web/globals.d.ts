// Globals of the page's classic scripts (vendored, untyped here): Leaflet and Swagger UI.
declare const L: any;
interface Window {
  SwaggerUIBundle: any;
  ui: any;
}
